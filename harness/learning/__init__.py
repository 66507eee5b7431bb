"""Learning from simulated scenes: ground-truth labels, labelled datasets, label precision in
physics, training the networks and their detection metric. Nothing here runs in a trial."""
