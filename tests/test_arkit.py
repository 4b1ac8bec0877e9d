"""The ARKit-52 bridge (profiles/arkit.py, profiles/data/arkit_blendshapes.csv)."""

from __future__ import annotations

import numpy as np
import pytest

from profiles import arkit
from profiles.tables import archetypal_profiles


def _centres(profile) -> np.ndarray:
    v = np.zeros(68)
    for j, r in profile.ranges.items():
        v[j - 1] = r.center
    return v


def test_the_52_names_in_arkit_order_each_with_faps():
    assert len(arkit.ARKIT_BLENDSHAPES) == 52 == len(set(arkit.ARKIT_BLENDSHAPES))
    assert list(arkit.ARKIT_BLENDSHAPES) == sorted(arkit.ARKIT_BLENDSHAPES, key=str.lower)
    B = arkit.basis()
    assert B.shape == (52, 68)
    assert np.all(np.any(B != 0, axis=1)), "every blendshape moves some FAP"
    assert not np.any(B[:, :2]), "no blendshape drives the high-level FAPs 1-2"


def test_every_term_names_its_source():
    for t in arkit.terms():
        assert t.basis.split()[0] in ("table5", "fapu", "irange", "share"), t
        if t.basis.startswith("table5"):
            # the value is the extreme some published profile reaches in that direction
            extremes = [v for p in archetypal_profiles() if t.fap in p.ranges for v in (p.ranges[t.fap].lo, p.ranges[t.fap].hi)]
            assert any(abs(abs(v) - abs(t.value)) < 1e-9 or abs(abs(v) - 2 * abs(t.value)) < 1.5 for v in extremes), t


def test_every_published_profile_is_within_reach():
    """Each FAP direction a Table 5 profile uses is reached by some blendshape at coefficient <= 1."""
    B = arkit.basis()
    for p in archetypal_profiles():
        for j, r in p.ranges.items():
            for v in (r.lo, r.hi):
                if v > 0:
                    assert B[:, j - 1].clip(min=0).sum() >= v, (p.emotion, p.index, j, v)
                elif v < 0:
                    assert (-B[:, j - 1]).clip(min=0).sum() >= -v, (p.emotion, p.index, j, v)


def test_blendshapes_to_faps_is_the_linear_model():
    f = arkit.blendshapes_to_faps({"jawOpen": 1.0})
    assert f[2] == 1252 and np.count_nonzero(f) == 1
    f = arkit.blendshapes_to_faps({"mouthSmileLeft": 0.5, "eyeBlinkRight": 1.0})
    assert f[11] == pytest.approx(170) and f[5] == pytest.approx(120) and f[19] == pytest.approx(870)
    batch = arkit.blendshapes_to_faps(np.eye(52))
    assert np.allclose(batch, arkit.basis())


@pytest.mark.parametrize(
    "bad, words",
    [
        ({"jawOpenn": 0.2}, "unknown ARKit blendshape"),
        ({"jawOpen": 1.5}, "[0, 1]"),
        ({"jawOpen": float("nan")}, "finite"),
        ({"jawOpen": "wide"}, "number"),
        (np.zeros(51), "shape"),
    ],
)
def test_bad_blendshape_input_is_refused_clearly(bad, words):
    with pytest.raises(arkit.ArkitError, match=None) as err:
        arkit.blendshapes_to_faps(bad)
    assert words in str(err.value)


def test_faps_to_blendshapes_recovers_a_blendshape_face():
    rng = np.random.default_rng(7)
    for _ in range(20):
        w = np.zeros(52)
        idx = rng.choice(52, size=5, replace=False)
        w[idx] = rng.uniform(0.2, 0.9, size=5)
        F = arkit.blendshapes_to_faps(w)
        back = arkit.faps_to_blendshapes(F)
        assert np.all((back >= 0) & (back <= 1))
        shown = arkit.blendshapes_to_faps(back)
        scale = np.abs(arkit.basis()).max(axis=0)
        rep = scale > 0
        assert np.max(np.abs(shown - F)[rep] / scale[rep]) < 0.06


def test_faps_to_blendshapes_batch_equals_frame_by_frame():
    frames = np.stack([_centres(p) for p in archetypal_profiles()[:6]])
    batch = arkit.faps_to_blendshapes(frames)
    single = np.stack([arkit.faps_to_blendshapes(f) for f in frames])
    assert np.allclose(batch, single)
    assert np.allclose(arkit.faps_to_blendshapes(np.zeros(68)), 0), "the neutral face is no blendshape"


def test_mirror_swaps_sides_and_is_an_involution():
    w = arkit.weights_array({"eyeBlinkLeft": 1.0, "jawLeft": 0.3, "browInnerUp": 0.5})
    m = arkit.mirror(w)
    d = arkit.weights_dict(m, drop_zero=True)
    assert d == {"eyeBlinkRight": 1.0, "jawRight": 0.3, "browInnerUp": 0.5}
    assert np.allclose(arkit.mirror(m), w)


def test_mediapipe_scores_drop_neutral_and_clip():
    w = arkit.from_mediapipe([("_neutral", 0.9), ("mouthSmileLeft", 0.8), ("jawOpen", 1.0000001)])
    assert w[arkit.blendshape_index("mouthSmileLeft")] == pytest.approx(0.8)
    assert w[arkit.blendshape_index("jawOpen")] == 1.0
    assert w.sum() == pytest.approx(1.8)


def test_quantised_frames_are_52_bytes_within_half_a_step():
    w = np.random.default_rng(1).uniform(0, 1, 52)
    data = arkit.quantize_weights(w)
    assert len(data) == 52
    assert np.max(np.abs(arkit.dequantize_weights(data) - w)) <= 0.5 / 255 + 1e-12
    with pytest.raises(arkit.ArkitError):
        arkit.dequantize_weights(b"\x00" * 51)


def test_arkit_json_names_the_faps_it_loses():
    out = arkit.arkit_json({"F3": 400, "F59": 100})
    assert len(out["blendshapes"]) == 52 and out["blendshapes"]["jawOpen"] > 0.2
    assert out["unrepresented"] == ["F59"]


def _analysis_emotion(face, values: np.ndarray) -> str:
    from profiles.analysis import analyze
    from profiles.track import Track

    track = Track.from_json({"neutral": face.feature_points(), "frames": [face.feature_points(values)], "fps": 25})
    return analyze(track).decisions[0]


#: Profiles whose round trip the analysis does not yet read as the same emotion (see the report in .coord/vision.md):
#: ARKit has 5 brow shapes for the 8 brow FAPs (no mid-brow shape, squeeze only with browDown), and the analysis
#: holds every feature a profile does not move at 0 within its noise floor, so the brow side effects cost the match.
KNOWN_LOSSY = {("anger", 1), ("anger", 2), ("joy", 1), ("joy", 2), ("joy", 3), ("disgust", 0), ("fear", 3), ("fear", 6), ("surprise", 2)}


@pytest.mark.parametrize(
    "profile",
    [
        pytest.param(p, marks=pytest.mark.xfail(strict=True, reason="ARKit brow basis too coarse for this profile (KNOWN_LOSSY)"))
        if (p.emotion, p.index) in KNOWN_LOSSY else p
        for p in archetypal_profiles()
    ],
    ids=lambda p: f"{p.emotion}-P{p.index}",
)
def test_round_trip_keeps_the_emotion_the_analysis_reads(profile):
    """FAPs -> blendshapes -> FAPs, shown on the predefined face model and read back by the analysis."""
    pytest.importorskip("profiles.analysis", reason="the analysis subsystem (issue 4) is not in this tree yet")
    from client.face_model import load_model

    face = load_model()
    values = _centres(profile)
    mask = values != 0
    before = _analysis_emotion(face, values)
    after_values = arkit.round_trip(values, mask)
    after = _analysis_emotion(face, after_values)
    assert after == before, f"{profile.emotion} P({profile.index}): analysis read {before} before, {after} after the ARKit round trip"
