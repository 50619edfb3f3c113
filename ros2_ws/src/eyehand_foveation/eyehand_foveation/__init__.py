"""Teacher-free foveation controller: vision, RProp MLP, data collection, training, evaluation, foveation node."""
