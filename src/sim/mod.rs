//! The simulated world (issue 6): being written; see the `recording` module for
//! the files it will produce.
