//! The simulated world (issue 3): the true robot, constraint planes, the probe,
//! repeatability noise and the simulated CMM. Pure and seeded; no I/O.
