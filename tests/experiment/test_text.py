import numpy as np
import pytest

from experiment.text import STRINGS, FontError, find_font, render_text


def test_both_languages_have_every_screen():
    assert set(STRINGS["en"]) == set(STRINGS["ja"])


@pytest.mark.parametrize("language", ["en", "ja"])
def test_text_screens_render(language):
    try:
        find_font(language)
    except FontError as err:
        pytest.skip(str(err))
    img = render_text(STRINGS[language]["instructions"], language, 28)
    assert img.dtype == np.uint8 and img.shape[2] == 4
    assert img.shape[0] > 3 * 28 and (img[..., 3] > 0).sum() > 2000  # several lines of visible glyphs


@pytest.mark.parametrize("language", ["en", "ja"])
def test_every_screen_is_drawn_as_pillow_renders_it_without_losing_a_pixel_row(language, demo_set, demo_protocol):
    """Each text screen drawn by the session (offscreen GL), against Pillow's image of the same string
    laid over the background: the same pixels, every row and column (the window is odd-sized, so a
    centred text lands on half pixels unless the renderer puts it on whole ones)."""
    from experiment.display import open_display
    from experiment.figure_bank import FigureBank
    from experiment.inputs import Inputs
    from experiment.layout import make_layout
    from experiment.session import Session
    try:
        find_font(language)
    except FontError as err:
        pytest.skip(str(err))
    p = demo_protocol.model_copy(update={"display": demo_protocol.display.model_copy(update={"language": language})})
    display = open_display("offscreen", size=(1281, 801), display_rate=60.0)
    try:
        layout = make_layout(p.display, p.monitor, p.figures, display.size, screen_width_px=display.screen_width_px)
        figures = FigureBank(demo_set, {(demo_set.targets[0], None)}, p.display.view_azimuth_deg, layout.figure_px,
                             bone_px=2.0, joint_px=2.0, colour=p.display.figure_colour)
        s = Session(p, display, Inputs(display), layout, figures)
        bg = np.round(255 * np.array(p.display.background)).astype(int)
        for key in ("instructions", "resumed", "practice_done", "break", "end", "confirm_quit"):
            s._frame([], s._screen_text(key))
            shown = s.renderer.read().astype(int)
            text = s._text(key, tuple(p.display.figure_colour)).astype(int)
            alpha = text[..., 3:] / 255.0
            want = np.round(text[..., :3] * alpha + bg * (1 - alpha))
            h, w = text.shape[:2]
            top, left = round(layout.middle[1] - h / 2), round(layout.middle[0] - w / 2)
            got = shown[top:top + h, left:left + w]
            assert np.abs(got - want).max() <= 1, (language, key)
            rows = [(np.abs(img - bg) > 8).any(axis=-1).any(axis=1).sum() for img in (shown, want)]
            assert rows[0] == rows[1], (language, key)  # every row of ink, in the whole window
    finally:
        display.close()
