"""lgpc learner package."""
