"""The first paper's published figures (Seemann, Nickel and Stiefelhagen 2004), once, for every table beside them."""

__all__ = ["PAPER", "PAPER_FIGURE_3_PAN", "PAPER_FIGURE_3_DRR"]

#: The paper's figures: (collection, test) -> input kind -> (pan, tilt) MAE in degrees, and the
#: direction recognition rates (pan error < 10 and < 20 deg; reported once per test).
PAPER = {
    ("portrait", "multi-user"): {"gray": (4.2, 2.9), "depth": (5.1, 3.8), "depth+gray": (3.2, 2.6),
                                 "drr": (0.943, 0.997), "source": "Tables 1 and 2"},
    ("portrait", "new-user"): {"gray": (9.6, 8.8), "depth": (11.0, 7.6), "depth+gray": (7.5, 6.7),
                               "drr": (0.752, 0.951), "source": "Tables 1 and 2"},
    ("portrait", "changed-lighting"): {"gray": (13.9, None), "depth": (9.6, None), "depth+gray": (10.6, None),
                                       "drr": (0.60, 0.876), "source": "Figure 3 (rates: the best input)"},
    ("robot", "multi-user"): {"gray": (4.6, 2.4), "depth": (8.0, 3.3), "depth+gray": (4.3, 2.1),
                              "drr": (0.914, 0.986), "source": "Tables 3 and 4"},
    ("robot", "new-user"): {"gray": (15.5, 6.3), "depth": (11.0, 5.7), "depth+gray": (9.7, 5.6),
                            "drr": (0.631, 0.904), "source": "Tables 3 and 4"},
}
#: Figure 3: pan mean deviation under changed lighting (trained in daylight), degrees.
PAPER_FIGURE_3_PAN = {kind: PAPER[("portrait", "changed-lighting")][kind][0]
                      for kind in ("gray", "depth", "depth+gray")}
#: Figure 3's best direction recognition rates (pan error < 10 and < 20 deg), as the text gives them.
PAPER_FIGURE_3_DRR = dict(zip(("drr10", "drr20"), PAPER[("portrait", "changed-lighting")]["drr"]))
