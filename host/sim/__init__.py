"""The simulated world: the rig's true geometry and firmware_sim nodes, rendered camera
images, and the paper's experiment. Only simulations use it; the control side never does."""
