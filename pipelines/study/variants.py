"""The comparison study's variants, tables, seeds, file names and the published figures quoted beside ours."""

SCORES_FILE = "scores.json"
RESULTS_MD = "results.md"
RESULTS_JSON = "results.json"
PLOT_LATENCY = "accuracy_vs_latency.png"
PLOT_CLOSED_LOOP = "rect_vs_closed_loop.png"
SINGLE_SEED = 500_000  # first closed-loop seed of the single-object rounds (never used to make datasets)
CLUTTER_SEED = 600_000  # first closed-loop seed of the clutter rounds

# name -> TrainConfig overrides. Identical configs (hc_mac_ca == ranet_rgbd) are trained once.
VARIANTS: dict[str, dict] = {
    "ranet_rgbd": {},
    "ranet_rgb": {"input": "rgb"},
    "ranet_d": {"input": "d"},
    "ggcnn2": {"arch": "ggcnn2"},
    "grconvnet": {"arch": "grconvnet"},
    "ca_only": {"hc": False, "mac": False},
    "mac_ca": {"hc": False},
    "hc_ca": {"mac": False},
    "hc_mac_ca": {},
    "mac_only": {"hc": False, "ca": False},
    "hc_only": {"mac": False, "ca": False},
}
FULL_ROW = "ranet_rgbd"  # trained with every seed of CompareConfig.seeds (the others with the first only)

# (variant, label) in the paper's row order.
TABLE1 = [("ggcnn2", "GG-CNN-like baseline"), ("ca_only", "CA"), ("mac_ca", "MAC + CA"), ("hc_ca", "HC + CA"),
          ("hc_mac_ca", "HC + MAC + CA (RANET)"), ("mac_only", "MAC"), ("hc_only", "HC")]
TABLE2 = [("ranet_d", "RANET, D"), ("ranet_rgb", "RANET, RGB"), ("ranet_rgbd", "RANET, RGB-D"),
          ("ggcnn2", "GG-CNN-like (GG-CNN2), RGB-D"), ("grconvnet", "GR-ConvNet-like, RGB-D")]

# Published figures for reference: Cornell rectangle-metric accuracy, image-wise / object-wise [%], and latency.
# Only figures this project's issues quote or that the baselines' own papers report; rows the RANET paper's
# ablation tables give (HC / MAC / CA, D / RGB) are not copied: the paper text is not available here to check them.
PUBLISHED: dict[str, str] = {
    "ranet_rgbd": "98.9 / 97.7, 17 ms on a V100 (RANET paper)",
    "hc_mac_ca": "98.9 / 97.7 (RANET paper)",
    "grconvnet": "97.7 / 96.6, Jacquard 94.6 (Kumra et al. 2020, GR-ConvNet RGB-D)",
    "ggcnn2": "73.0 / 69.0 (GG-CNN, Morrison et al. 2018, as tabulated by Kumra et al.); Jacquard 84 (GG-CNN2)",
}
NOT_PUBLISHED = "not copied (see the paper)"
