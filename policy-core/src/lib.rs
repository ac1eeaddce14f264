//! Onboard actor inference for one robot, and the policy blob format.
#![no_std]
#![forbid(unsafe_code)]
