"""The documented view (issue 17): a camera at azimuth 0 stands on the figure's left, so it walks to
the screen's left; at 90 in front, so its left hand is on the screen's right. Checked on an asymmetric
figure through the one projection, the lab's figure bank and GL renderer, and the online export's clips."""
import numpy as np
import pytest

from stimuli.store import project

# a figure facing +Z: its left hand (+X) raised to the side, its right hand down, its nose forward
FIGURE = np.array([[0.0, 100.0, 0.0],    # 0 pelvis
                   [0.0, 160.0, 0.0],    # 1 neck
                   [20.0, 170.0, 0.0],   # 2 left hand, raised
                   [-20.0, 100.0, 0.0],  # 3 right hand, down
                   [0.0, 165.0, 12.0]])  # 4 nose


def test_the_projection_shows_what_a_camera_at_the_azimuth_sees():
    side = project(FIGURE, 0.0)
    assert side[4, 0] < side[1, 0]  # from the figure's left: the nose (its front) points to the screen's left
    front = project(FIGURE, 90.0)
    assert front[2, 0] > 0 > front[3, 0]  # from the front: its left hand on the screen's right
    right = project(FIGURE, 180.0)
    assert right[4, 0] > right[1, 0]  # from its right side it walks to the screen's right
    three_quarter = project(FIGURE, 45.0)
    assert three_quarter[4, 0] < three_quarter[1, 0] and three_quarter[2, 0] > three_quarter[3, 0]
    np.testing.assert_allclose(side[:, 1], FIGURE[:, 1])  # up stays up


def test_the_lab_draws_the_documented_view(demo_set):
    """The figure bank (run_session's projected clips) and the GL renderer: at 90 the left hand lies to
    the screen's right of the right hand, in the pixels read back from the framebuffer."""
    moderngl = pytest.importorskip("moderngl")
    from experiment.figure_bank import FigureBank
    from experiment.gl_renderer import Renderer
    hands = demo_set.manifest["skeleton"]["hands"]  # (left, right)
    key = (demo_set.walkers[0], None)
    bank = FigureBank(demo_set, {key}, 90.0, 300.0, bone_px=3.0, joint_px=0.0, colour=(1.0, 1.0, 1.0))
    clip = bank.clips[key]
    assert np.mean(clip[:, hands[0], 0] > clip[:, hands[1], 0]) > 0.95
    ctx = moderngl.create_standalone_context(backend="egl")
    fbo = ctx.simple_framebuffer((400, 400))
    fbo.use()
    renderer = Renderer(ctx, (400, 400))
    renderer.clear((0.0, 0.0, 0.0))
    frame = clip[0] + [200.0, 200.0]
    dots = np.array([[*frame[hands[0]], *frame[hands[0]], 6.0, 1.0, 0.0, 0.0, 1.0],
                     [*frame[hands[1]], *frame[hands[1]], 6.0, 0.0, 0.0, 1.0, 1.0]], dtype="f4")
    renderer.segments(dots)
    image = renderer.read().astype(int)
    red_x = np.nonzero(image[..., 0] > 128)[1].mean()
    blue_x = np.nonzero(image[..., 2] > 128)[1].mean()
    assert red_x > blue_x  # the left hand (red) drawn right of the right hand (blue)
    ctx.release()


def test_the_online_clips_are_projected_the_same_way(demo_set, demo_protocol):
    from experiment.online.export import _clips
    index, data = _clips(demo_set, demo_protocol)
    hands = demo_set.manifest["skeleton"]["hands"]
    key = f"{demo_set.targets[0]}|original"
    entry = index[key]
    xy = np.frombuffer(data, dtype="<f4", offset=entry["offset"],
                       count=entry["frames"] * entry["points"] * 2).reshape(entry["frames"], entry["points"], 2)
    expected = project(demo_set.positions(demo_set.targets[0], None).astype(float),
                       demo_protocol.display.view_azimuth_deg)
    assert np.corrcoef(xy[..., 0].ravel(), expected[..., 0].ravel())[0, 1] > 0.999  # the page draws x as given
    assert np.mean(xy[:, hands[0], 0] > xy[:, hands[1], 0]) > 0.5  # at 45 the left hand is the right one on screen
