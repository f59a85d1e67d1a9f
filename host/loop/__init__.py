"""The control loop: the link to the nodes on the bus, the vision correction, the closed
loop itself and the rig session that brings it all up and down."""
