"""Telemetry simulator: truth model, sensor models and the bags they write.

``scenario`` parses a scenario YAML into segments; ``truth`` builds the commanded and true
motion; ``propulsion`` the thruster pulses, main-engine burn and true ΔV; ``sensors`` the
IRU, SRU and the onboard estimator; ``simulate`` runs them all; ``bagout`` writes the bag.
"""
