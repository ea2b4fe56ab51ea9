//! What a forward pass keeps for the backward pass.

/// What a forward pass keeps.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Record {
    /// Only what the next round needs (planning).
    Inference,
    /// Every intermediate, for [`PropNet::backward`](super::PropNet::backward) (training).
    Training,
}
