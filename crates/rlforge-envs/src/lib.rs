//! rlforge-envs.
