//! The identifier (issue 6): error models, the Hopfield network and its
//! comparators.
