//! MPPI (model predictive path integral) planning and a learned message-passing
//! dynamics model over object keypoints. Filled in by the MPPI/dynamics work.
