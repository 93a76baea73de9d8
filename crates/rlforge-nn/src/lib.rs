//! rlforge-nn.
