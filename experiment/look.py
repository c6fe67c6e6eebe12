"""The drawing constants of the task (experiment/task.py): sizes in degrees of visual angle are
multiplied by the layout's pixels per degree and scale; `*_px` are pixels; colours RGB 0-1. The lab
and the page draw with the same ones (the page reads them from study.json's "task")."""

LOOK = {
    "box_figure_share": 0.35,      # box outline colour: this share of the figure colour, the rest background
    "box_line_px": 2.0,
    "mark_line_px": 4.0,
    "text_deg": 0.6, "text_min_px": 14,
    "line_spacing": 0.5,           # extra space between text lines, in text heights
    "word_gap": 0.8,               # a mark's word: its centre this many text heights above its box's bottom
    "cross_arm_deg": 0.4, "cross_line_deg": 0.08, "cross_line_min_px": 2.0,
    "bone_min_px": 1.0,
    "fit": 0.98,                   # the search display may fill this share of the window's width and height
    "dropped_frame_periods": 1.5,  # a frame interval over this many refresh periods counts as dropped
    "colours": {"right": (0.1, 0.8, 0.2), "wrong": (0.9, 0.15, 0.1), "reveal": (1.0, 0.8, 0.1),
                "seen": (0.2, 0.55, 1.0)},
}
