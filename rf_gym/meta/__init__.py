"""The meta-environment: the search configuration, the search core, actions and racing, and
the Gymnasium and PettingZoo front ends."""
