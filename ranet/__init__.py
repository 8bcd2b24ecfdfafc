"""ranet: the RANET grasp network and everything about 2-D grasps (no MuJoCo)."""

INPUT_SIZE = 224  # [px] side of the network's square input: the size it is trained, exported and run at
