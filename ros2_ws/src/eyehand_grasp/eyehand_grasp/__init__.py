"""Eye-arm model: abstract recurrent neural network (Neural Gas + mixture of PPCA), baselines, evaluation, grasp node."""
