//! rlforge-agents.
