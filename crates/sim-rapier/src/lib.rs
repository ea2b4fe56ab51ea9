//! A rapier tabletop with a Kinova Gen3 arm: RGB-D, instance and synthetic
//! descriptor rendering from corner cameras, and push execution.
