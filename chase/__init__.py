"""The chase command line: one entry point for sitl, train, eval, fly, replay, dataset and detector."""
