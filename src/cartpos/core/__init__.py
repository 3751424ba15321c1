"""The cart's core: dynamics (CartParams, the integrators), state keyings, schedules, validation."""
