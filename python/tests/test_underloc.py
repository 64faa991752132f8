"""Tests of the Python module `underloc` on synthetic images (ctest -R python/underloc).

Run by hand: PYTHONPATH=<build>/python /usr/bin/python3 -m pytest -q python/tests
"""
import gc

import cv2
import numpy as np
import pytest

import underloc

SIZE = (640, 480)  # width, height
# A moderate perspective warp (scale, rotation, shift, tilt) of a SIZE image.
KNOWN_H = np.array([[0.92, 0.10, 25.0], [-0.08, 0.95, 30.0], [6e-5, -4e-5, 1.0]])


def synthetic_image(seed, size=SIZE):
    """Random ellipses and rectangles of random colours on a random background, lightly
    blurred: many distinct blobs and corners for SIFT, a different image for every seed."""
    rng = np.random.default_rng(seed)
    w, h = size
    img = np.empty((h, w, 3), np.uint8)
    img[:] = rng.integers(40, 200, 3)
    for i in range(400):
        colour = tuple(int(c) for c in rng.integers(0, 256, 3))
        cx, cy = int(rng.integers(0, w)), int(rng.integers(0, h))
        if i % 2 == 0:
            axes = (int(rng.integers(3, 30)), int(rng.integers(3, 30)))
            cv2.ellipse(img, (cx, cy), axes, float(rng.uniform(0, 180)), 0, 360, colour, -1,
                        cv2.LINE_AA)
        else:
            dx, dy = rng.integers(-40, 40, 2)
            cv2.rectangle(img, (cx, cy), (cx + int(dx), cy + int(dy)), colour, -1, cv2.LINE_AA)
    return cv2.GaussianBlur(img, (0, 0), 1.0)


def warp(img, H=KNOWN_H):
    return cv2.warpPerspective(img, H, (img.shape[1], img.shape[0]))


def corner_error(H, truth, size=SIZE):
    """Mean distance between where two homographies send the image corners, pixels."""
    w, h = size
    corners = np.array([[0, 0], [w - 1, 0], [w - 1, h - 1], [0, h - 1]], np.float64)
    p = cv2.perspectiveTransform(corners[None], H)[0]
    q = cv2.perspectiveTransform(corners[None], truth)[0]
    return float(np.linalg.norm(p - q, axis=1).mean())


def test_module_metadata():
    assert underloc.__version__
    assert isinstance(underloc.has_learned_models(), bool)
    assert issubclass(underloc.Error, RuntimeError)
    assert issubclass(underloc.OptionError, underloc.Error)
    assert issubclass(underloc.OptionError, ValueError)


def test_register_known_homography():
    a = synthetic_image(1)
    r = underloc.register(a, warp(a))
    assert r.accepted, r.reason
    assert r.reason == ""
    assert r.H.shape == (3, 3) and r.H.dtype == np.float64
    assert r.num_inliers >= 100 and r.num_matches >= r.num_inliers
    assert 0 <= r.reprojection_error_px < 1.0
    assert 0 < r.predicted_corner_error_px < 1.0
    # Measured 0.04-0.09 px over five seeds; 1 px leaves margin for other OpenCV builds.
    assert corner_error(r.H, KNOWN_H) < 1.0


def test_register_options_and_non_contiguous_input():
    a = synthetic_image(2)
    b = warp(a)
    # A BGR view with negative strides (cv2 would copy it too); the module copies it.
    r = underloc.register(a[:, ::-1][:, ::-1], b, max_keypoints=1024, magsac_restarts=1, threads=1)
    assert r.accepted, r.reason
    assert max(r.num_keypoints) <= 1024
    assert corner_error(r.H, KNOWN_H) < 1.5


def test_register_unrelated_images_rejected():
    rng = np.random.default_rng(7)
    a = cv2.GaussianBlur(rng.integers(0, 256, (480, 640, 3), dtype=np.uint8), (0, 0), 2.0)
    b = cv2.GaussianBlur(rng.integers(0, 256, (480, 640, 3), dtype=np.uint8), (0, 0), 2.0)
    r = underloc.register(a, b)
    assert not r.accepted
    assert r.reason


def test_bad_arrays_raise_value_error():
    a = synthetic_image(3)
    with pytest.raises(ValueError, match="uint8"):
        underloc.register(a.astype(np.float32), a)
    with pytest.raises(ValueError, match="H x W x 3"):
        underloc.register(a, cv2.cvtColor(a, cv2.COLOR_BGR2GRAY))
    with pytest.raises(ValueError, match="H x W x 3"):
        underloc.register(a, np.zeros((480, 640, 4), np.uint8))


def test_unknown_option_raises_type_error_naming_it():
    a = synthetic_image(4)
    with pytest.raises(TypeError, match="max_keypionts"):
        underloc.register(a, a, max_keypionts=100)


def test_bad_option_value_raises_option_error():
    a = synthetic_image(4)
    with pytest.raises(underloc.OptionError, match="max_keypoints"):
        underloc.register(a, a, max_keypoints=-5)


def test_final_registration_options_and_report():
    a = synthetic_image(5)
    b = warp(a)
    r = underloc.register(a, b)  # the defaults refine the final registration
    assert r.accepted, r.reason
    assert {"refined", "refine_method", "fallback_applied", "full_resolution", "note"} <= set(
        r.refinement)
    assert r.refined == r.refinement["refined"]
    # The ECC's robust second pass is on by default and can be switched off by its flag's name.
    one = underloc.register(a, b, ecc_robust=False)
    assert one.accepted, one.reason
    assert one.refinement["ecc_robust_excluded"] == 0 and not one.refinement["ecc_robust_kept"]
    assert r.refinement["ecc_robust_kept"] and r.refinement["ecc_robust_excluded"] > 0
    # The local contrast normalisation is on by default; off, the ECC sees other images (its NCC
    # differs) and still registers the pair.
    flat = underloc.register(a, b, ecc_local_contrast=0)
    assert flat.accepted and flat.refined, flat.refinement
    assert flat.refinement["ncc_after"] != r.refinement["ncc_after"]
    assert corner_error(flat.H, KNOWN_H) < 1.0 and corner_error(r.H, KNOWN_H) < 1.0
    off = underloc.register(a, b, refine="none", full_res=False, fallback="none", contrast="auto")
    assert off.accepted, off.reason
    assert not off.refined and off.refinement["refine_method"] == ""
    assert corner_error(off.H, KNOWN_H) < 1.0
    with pytest.raises(underloc.OptionError, match="photometric"):
        underloc.register(a, b, refine="lk")
    with pytest.raises(underloc.OptionError, match="contrast"):
        underloc.register(a, b, contrast="sometimes")


@pytest.fixture(scope="module")
def database(tmp_path_factory):
    """A folder of 5 synthetic images and its index (built once for the tests below)."""
    root = tmp_path_factory.mktemp("db")
    images = root / "images"
    images.mkdir()
    for i in range(5):
        assert cv2.imwrite(str(images / f"img_{i}.png"), synthetic_image(10 + i))
    index = underloc.Index.build(images, root / "index", max_keypoints=1024, vlad_clusters=16,
                                 quiet=True)
    return root, index


def test_index_build(database):
    root, index = database
    assert index.size == 5 and len(index) == 5
    assert sorted(index.keys()) == [f"img_{i}.png" for i in range(5)]
    assert index.build_summary["total"] == 5 and index.build_summary["failed"] == 0
    assert index.options["features"]["max_keypoints"] == 1024
    assert index.options["global"]["vlad"]["num_clusters"] == 16
    opened = underloc.Index.open(root / "index")
    assert opened.keys() == index.keys()
    assert opened.build_summary is None
    uncached = underloc.Index.open(root / "index", feature_cache_mb=0)
    assert uncached.keys() == index.keys()
    with pytest.raises(underloc.Error, match="feature_cache_mb"):
        underloc.Index.open(root / "index", feature_cache_mb=-1)


def test_index_keeps_full_resolution_features(tmp_path):
    images = tmp_path / "images"
    images.mkdir()
    for i in range(3):
        assert cv2.imwrite(str(images / f"img_{i}.png"), synthetic_image(20 + i))
    index = underloc.Index.build(images, tmp_path / "index", vlad_clusters=8, quiet=True,
                                 keep_full_res_features=True, full_res_keypoints=512)
    assert index.options["keep_full_resolution_features"] is True
    assert index.options["full_resolution_keypoints"] == 512
    assert len(list((tmp_path / "index" / "features").glob("*.full.ulf"))) == 3
    with pytest.raises(underloc.OptionError, match="full_resolution_keypoints"):
        underloc.Index.build(images, tmp_path / "bad", keep_full_res_features=True,
                             full_res_keypoints=3, quiet=True)


def test_query_finds_the_right_image(database):
    root, index = database
    relocalizer = underloc.Relocalizer(index, top_k=3, quiet=True)
    result = relocalizer.query(warp(synthetic_image(12)), "q")
    assert result.query == "q"
    assert result.best is not None
    assert result.best.db == "img_2.png"
    assert index.keys()[result.best.db_index] == "img_2.png"
    assert result.accepted and result.best.accepted
    assert [c.rank for c in result.candidates] == [1, 2, 3]
    assert all(-1.0 <= c.global_score <= 1.0 for c in result.candidates)
    # The query is img_2 warped by KNOWN_H: H (query -> database) is the inverse warp (measured
    # 0.04-0.11 px over the five database images).
    assert corner_error(result.best.H, np.linalg.inv(KNOWN_H)) < 1.5
    assert result.best.num_inliers > 50
    assert result.best.reprojection_error_px < 1.0
    assert 0 < result.best.predicted_corner_error_px < 1.5


def test_relocalizer_keeps_its_index_alive(database):
    root, _ = database
    relocalizer = underloc.Relocalizer(underloc.Index.open(root / "index"), top_k=2, quiet=True)
    gc.collect()  # the Index above has no other reference
    result = relocalizer.query(synthetic_image(13))
    assert result.best is not None and result.best.db == "img_3.png"


def test_relocalizer_run_over_a_folder(database, tmp_path):
    root, index = database
    cv2.imwrite(str(tmp_path / "q1.png"), warp(synthetic_image(11)))
    (tmp_path / "broken.png").write_bytes(b"not a png")
    results = underloc.Relocalizer(index, top_k=2, quiet=True).run(tmp_path)
    by_key = {r.query: r for r in results}
    assert by_key["q1.png"].ok and by_key["q1.png"].best.db == "img_1.png"
    assert not by_key["broken.png"].ok and by_key["broken.png"].error


def test_errors_carry_the_cpp_message(tmp_path):
    with pytest.raises(underloc.Error, match="no_index") as info:
        underloc.Index.open(tmp_path / "no_index")
    assert isinstance(info.value, RuntimeError)
    with pytest.raises(underloc.Error):
        underloc.register(np.zeros((0, 0, 3), np.uint8), synthetic_image(5))


def test_navigation_normalised_index_and_query(tmp_path):
    """A VSLAM-LAB sequence with headings in nav.csv: the index turns its views north-up, and a
    query turned a quarter (its heading says so) registers in original pixels."""
    seq = tmp_path / "seq"
    (seq / "rgb_0").mkdir(parents=True)
    rgb, nav = ["ts_rgb_0 (ns),path_rgb_0"], ["ts (ns),heading (rad),altitude (m)"]
    for i in range(4):
        assert cv2.imwrite(str(seq / "rgb_0" / f"{i}.png"), synthetic_image(30 + i))
        rgb.append(f"{i},rgb_0/{i}.png")
        nav.append(f"{i},0.0,2.0")
    (seq / "rgb.csv").write_text("\n".join(rgb) + "\n")
    (seq / "nav.csv").write_text("\n".join(nav) + "\n")
    index = underloc.Index.build(seq, tmp_path / "index", normalize="auto", max_keypoints=1024,
                                 vlad_clusters=16, quiet=True)
    assert index.build_summary["normalize"] == "nav"
    assert index.options["preprocess"]["normalize"] == "nav"
    assert index.options["preprocess"]["normalize_altitude_m"] == 2.0
    # Turned 90 degrees clockwise on screen, the image's up points west: heading -90 degrees.
    query = cv2.rotate(synthetic_image(32), cv2.ROTATE_90_CLOCKWISE)
    result = underloc.Relocalizer(index, top_k=2, quiet=True).query(
        query, "q", heading=-np.pi / 2, altitude=2.0)
    assert result.accepted and result.best.db == "rgb_0/2.png"
    h = SIZE[1]
    truth = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, h - 1.0], [0.0, 0.0, 1.0]])
    assert corner_error(result.best.H, truth, size=(SIZE[1], SIZE[0])) < 1.0


SQUIDLE_EXPORT = (
    ",path_best,timestamp_start,pose.alt,pose.data.roll,pose.data.pitch,pose.data.heading,"
    "pose.lat,pose.dep,pose.lon\n"
    + "".join(
        f"{i},http://h.example/c17/d1/images/A{i}.png,2017-08-17 03:{i:02d}:00,2.0,0,0,1.5,"
        f"{26.66984 + i * 1e-5:.8f},37.0,127.86568\n" for i in range(6))
    + "".join(
        f"{i},http://h.example/c18/d2/images/B{i}.png,2018-10-02 01:{i:02d}:00,2.0,0,0,1.6,"
        f"{26.66984 + i * 1e-5:.8f},37.0,127.86569\n" for i in range(6, 10)))


def test_import_plan_and_bench_on_positions(tmp_path):
    export = tmp_path / "export.csv"
    export.write_text(SQUIDLE_EXPORT)
    seqs = underloc.import_squidle(str(export), str(tmp_path / "seq"), positions_only=True,
                                   split_by="deployment")
    assert [s.split("/")[-1] for s in seqs] == ["c17_d1", "c18_d2"]
    plan = underloc.plan(seqs[0], seqs[1], str(tmp_path / "plan"), radius_m=10.0,
                         distance="haversine")
    assert plan["queries_with_positive"] == 4
    assert plan["cover_size"] >= 1
    results = underloc.bench(seqs[0], seqs[1], str(tmp_path / "bench"), protocol="underloc-code",
                             radius_m=10.0)
    assert results["protocol"]["name"] == "underloc-code"
    assert [m["name"] for m in results["methods"]] == ["Random guesser"]
    closed = results["methods"][0]["random_guesser"]["closed_form"]["1"]
    assert closed == pytest.approx(plan["random_recall_closed_form"]["1"])
    with pytest.raises(underloc.OptionError):
        underloc.bench(seqs[0], seqs[1], str(tmp_path / "bench2"), protocol="underloc-code")



def test_track_regions_labels_every_kind_of_change():
    a = np.zeros((120, 200), np.uint8)
    b = np.zeros_like(a)
    cv2.circle(a, (40, 60), 15, 1, -1)  # grows
    cv2.circle(b, (40, 60), 20, 1, -1)
    cv2.circle(a, (120, 60), 15, 1, -1)  # dies
    cv2.circle(b, (170, 60), 15, 1, -1)  # is born
    t = underloc.track_regions([a, b], classes={0: "sand", 1: "coral"},
                               visit_names=["2016", "2017"])
    assert t["counts"]["grow"] == 1
    assert t["counts"]["dead"] == 1
    assert t["counts"]["born"] == 1
    assert t["tracks"] == 3
    assert "2016,2017,grow,coral,1,1,1," in t["transitions_csv"]
    with pytest.raises(ValueError):
        underloc.track_regions([a.astype(np.float32), b], classes={0: "sand", 1: "coral"})
    with pytest.raises(underloc.Error):
        underloc.track_regions([a], classes={0: "sand", 1: "coral"})


def test_detect_change_finds_a_bleached_disk_through_h():
    rng = np.random.default_rng(7)
    db = np.clip(rng.normal(140, 25, (240, 320, 3)), 0, 255).astype(np.uint8)
    db = cv2.GaussianBlur(db, (0, 0), 1.5)
    truth = np.zeros((240, 320), np.uint8)
    cv2.circle(truth, (200, 120), 40, 255, -1)
    db[truth > 0] = (db[truth > 0] * 0.5).astype(np.uint8)  # a dark colony
    seen = db.copy()
    seen[truth > 0] = np.clip(seen[truth > 0].astype(int) + (90, 80, 70), 0, 255)  # bleached
    # The query is the database scene shifted by (12, -7): H maps it back.
    shift = np.float64([[1, 0, 12], [0, 1, -7]])
    query = cv2.warpAffine(seen, shift, (320, 240), borderMode=cv2.BORDER_REFLECT)
    H = np.float64([[1, 0, -12], [0, 1, 7], [0, 0, 1]])
    r = underloc.detect_change(db, query, H=H)
    inside = r["overlap"] > 0
    assert inside.sum() == (320 - 12) * (240 - 7)
    got, want = r["changed"] > 0, (truth > 0) & inside
    assert (got & want).sum() / (got | want).sum() > 0.85
    assert r["regions"] == 1
    assert r["options"]["refit_passes"] == 1
    # The normalised query: black outside the overlap, the database image's values where the
    # scene did not change.
    qn = r["query_normalised"]
    assert qn.shape == db.shape and qn.dtype == np.uint8
    assert not qn[~inside].any()
    calm = inside & (cv2.dilate(truth, np.ones((5, 5), np.uint8)) == 0)
    assert np.abs(qn[calm].astype(int) - db[calm].astype(int)).mean() < 3
    strict = underloc.detect_change(db, query, H=H, z_high=30.0, z_low=30.0, threshold="noise")
    assert strict["changed_px"] < r["changed_px"]
    # The fit direction is an option by name and reported with the contrast that chose it.
    assert r["contrast_ratio"] > 0
    assert r["norm_fit"] == ("query_on_database" if r["contrast_ratio"] < 1 else "database_on_query")
    forward = underloc.detect_change(db, query, H=H, norm_fit="database_on_query")
    assert forward["norm_fit"] == "database_on_query"
    assert forward["options"]["norm_fit"] == "database_on_query"
    with pytest.raises(underloc.Error, match="norm_fit"):
        underloc.detect_change(db, query, H=H, norm_fit="both")
    with pytest.raises(TypeError, match="z_lo"):
        underloc.detect_change(db, query, H=H, z_lo=3.0)
    with pytest.raises(ValueError):
        underloc.detect_change(db, query[:100])
    with pytest.raises(underloc.OptionError):
        underloc.detect_change(db, query, H=H, refit_passes=9)
