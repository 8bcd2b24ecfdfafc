"""The comparison study's variants, tables, seeds, file names and the published figures quoted beside ours."""

SCORES_FILE = "scores.json"
RESULTS_MD = "results.md"
RESULTS_JSON = "results.json"
PLOT_LATENCY = "accuracy_vs_latency.png"
PLOT_CLOSED_LOOP = "rect_vs_closed_loop.png"
SINGLE_SEED = 500_000  # first closed-loop seed of the single-object rounds (never used to make datasets)
CLUTTER_SEED = 600_000  # first closed-loop seed of the clutter rounds
PROTOCOL_SEED = 2_000_000  # first seed of the held-out-family protocol rounds (the seeds docs/families.md used)
TRAINING_CURVES = "training_curves.png"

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
SHIPPED = "shipped"  # the shipped RANET weights (ranet/weights), scored as a row of their own, never trained here
# the rows that also get the columns with scope "main" (packed): the full RANET and the two baselines
MAIN_ROWS = (FULL_ROW, "ggcnn2", "grconvnet")
# depth noise is asked of the modality rows too: does colour help once the depth image degrades?
NOISE_ROWS = MAIN_ROWS + ("ranet_rgb", "ranet_d")
# ClosedLoop.scope -> (the variants whose first-seed run gets the column, how the report names them)
SCOPES: dict[str, tuple[tuple[str, ...], str]] = {
    "main": (MAIN_ROWS, "the full RANET (first seed) and the two baselines"),
    "noise": (NOISE_ROWS, "the full RANET (first seed), the two baselines and the RGB-only and depth-only rows"),
}

# (variant, label) in the paper's row order.
TABLE1 = [("ggcnn2", "GG-CNN-like baseline"), ("ca_only", "CA"), ("mac_ca", "MAC + CA"), ("hc_ca", "HC + CA"),
          ("hc_mac_ca", "HC + MAC + CA (RANET)"), ("mac_only", "MAC"), ("hc_only", "HC")]
TABLE2 = [("ranet_d", "RANET, D"), ("ranet_rgb", "RANET, RGB"), ("ranet_rgbd", "RANET, RGB-D"),
          ("ggcnn2", "GG-CNN-like (GG-CNN2), RGB-D"), ("grconvnet", "GR-ConvNet-like, RGB-D"),
          (SHIPPED, "RANET, RGB-D, shipped weights (trained on primitives)")]

# Published figures (../shared/PAPER_FIGURES.md): the RANET paper's Tables 1-3, on Cornell and Jacquard, real images
# and human-labelled rectangles, the authors' schedule (Adam 1e-4, batch 64, 50 epochs, V100). Not ours.
PUBLISHED: dict[str, str] = {
    "ggcnn2": "Table 1: 75; Table 2: IW 73.0 / OW 69.0, 19 ms (GG-CNN); Table 3 Jacquard: 84",
    "ca_only": "Table 1: 94.3",
    "mac_ca": "Table 1: 96.6",
    "hc_ca": "Table 1: 96.6",
    "hc_mac_ca": "Table 1: 98.9",
    "mac_only": "Table 1: 94.3",
    "hc_only": "Table 1: 95.5",
    "ranet_d": "Table 2: IW 94.4 / OW 96.6, 17 ms",
    "ranet_rgb": "Table 2: IW 97.7 / OW 96.6, 17 ms",
    "ranet_rgbd": "Table 2: IW 98.9 / OW 97.7, 18 ms; Table 3 Jacquard: 93.9",
    "grconvnet": "Table 2: IW 97.7 / OW 96.6, 20 ms (GR-ConvNet)",
    SHIPPED: "(as RANET, RGB-D)",
}
NOT_PUBLISHED = "–"
PUBLISHED_NOTE = ("published, Cornell / Jacquard % (RANET paper, not this benchmark)")
