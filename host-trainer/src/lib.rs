//! MASAC and MAMBPO training for decentralized multi-robot policies.
