"""Infrastructure: atomic output sets (io), folder and store locks, resource sizing."""
