"""The export formats and the file endings each takes (no numpy: the command line's --help and
its argument checks read them)."""

FORMATS = ("graspnet", "poses", "ros-poses", "moveit-grasps")
SUFFIXES = {"graspnet": (".npy",), "poses": (".npy", ".json"),
            "ros-poses": (".yaml", ".yml", ".json"), "moveit-grasps": (".yaml", ".yml", ".json")}
