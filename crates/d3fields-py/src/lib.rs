//! Python bindings of d3fields: numpy in, numpy out. Filled in by the Python-binding work.
