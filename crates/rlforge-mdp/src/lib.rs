//! rlforge-mdp.
