//! The particle world of the paper's MPE fork, and the firmware runner.
