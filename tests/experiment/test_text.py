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
