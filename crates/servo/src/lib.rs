//! Eye-to-hand visual servoing: image Jacobians and the control law (pure, no I/O).
