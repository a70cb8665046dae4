"""The simulated plant: stepper, rollers, nip contact, sheet models, device models."""
