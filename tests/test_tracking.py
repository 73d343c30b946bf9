"""Tracking: ids persist through motion, noise and short misses, end after max_age, and the
ground velocity matches the motion; Frames gain track ids in their JSON."""

from __future__ import annotations

import json

import numpy as np
import pytest
from mcap.reader import make_reader

from unified_net.core.results import Detection, Detections, Frame, RobotPose, RobotPoses
from unified_net.tracking.frames import FrameTracker
from unified_net.tracking.tracker import Tracker, TrackerConfig

DT = 1 / 30


def test_two_balls_keep_their_ids_and_velocities_through_noise_and_a_short_miss():
    rng = np.random.default_rng(0)
    tracker = Tracker()
    start = np.array([[0.0, 0.0], [0.0, 0.8]])  # 0.8 m apart, both rolling along x
    speed = np.array([[2.0, 0.0], [-1.0, 0.5]])
    ids = []
    for k in range(60):
        if 20 <= k < 26:  # 6 frames (0.2 s) unseen: fewer than max_age
            continue
        pos = start + speed * k * DT + rng.normal(0, 0.03, (2, 2))
        out = tracker.update(k * DT, [("ball", (0, 0), tuple(p)) for p in pos])
        ids.append([i for i, _ in out])
        velocities = [v for _, v in out]
    assert all(row == ids[0] for row in ids) and len(set(ids[0])) == 2
    np.testing.assert_allclose(velocities, speed, atol=0.3)


def test_a_track_ends_after_max_age_and_the_next_observation_starts_a_new_one():
    tracker = Tracker(TrackerConfig(max_age=0.3))
    (first, _), = tracker.update(0.0, [("robot", (100, 100), None)])
    (same, _), = tracker.update(0.2, [("robot", (102, 100), None)])
    (later, _), = tracker.update(0.6, [("robot", (104, 100), None)])  # 0.4 s unseen
    assert first == same and later != first


def test_spaces_and_kinds_do_not_mix_and_the_gate_holds():
    tracker = Tracker(TrackerConfig(gate_px=50))
    (a, _), (b, _) = tracker.update(0.0, [("ball", (100, 100), (1.0, 1.0)), ("robot", (100, 100), None)])
    out = tracker.update(DT, [("ball", (100, 100), None), ("robot", (300, 100), None)])  # the ball in pixels now; the robot jumped 200 px
    assert (a, b) == (1, 1)  # ids count per kind
    assert out[0][0] == 2  # a ball seen in pixels does not join the ball's ground track
    assert out[1][0] == 2  # beyond the gate: a new robot track
    assert out[0][1] is None  # an image track has no ground velocity


def test_weak_observations_only_continue_the_tracks_the_strong_ones_left():
    tracker = Tracker(TrackerConfig(gate_px=50))
    (ball, _), = tracker.update(0.0, [("ball", (100, 100), None)])
    # a strong and a weak ball near the track: the strong one takes it, the weak one starts nothing
    out = tracker.update(DT, [("ball", (300, 100), None), ("ball", (104, 100), None)], weak=[False, True])
    assert out[0][0] == 2 and out[1] == (ball, None)  # the far strong ball starts track 2; the weak one continues track 1
    out = tracker.update(2 * DT, [("ball", (108, 100), None), ("ball", (500, 400), None)], weak=[False, True])
    assert out[0][0] == ball and out[1] is None  # a weak ball that continues no track is no track
    assert sorted(t.id for t in tracker.tracks) == [1, 2]


def test_weak_candidates_are_kept_where_they_continue_a_track_and_dropped_elsewhere():
    threshold = {"ball": 0.5}
    track = FrameTracker(weak=lambda name, d: d.score < threshold[d.cls])
    kept = []
    for k, score in enumerate([0.9, 0.9, 0.3, 0.3, 0.9]):  # a blurred ball: two frames below its threshold
        ball = Detection("ball", score, 100 + 5 * k, 200)
        stray = Detection("ball", 0.3, 400, 50)  # weak and far from any track
        frame = Frame(640, 480, {"ball_goal": Detections((ball, stray))}, stamp_ns=int(k * DT * 1e9))
        kept.append([(d["score"], d["track_id"]) for d in track(frame).to_dict()["detections"]])
    assert kept == [[(0.9, 1)], [(0.9, 1)], [(0.3, 1)], [(0.3, 1)], [(0.9, 1)]]


def test_the_tracking_parser_decodes_weaker_balls_that_the_model_parser_calls_weak():
    from unified_net.decode.parser import FrameParser

    parser = FrameParser({"ball_goal": {"threshold": {"ball": 0.4, "goalpost": 0.3, "robot": 0.3}}})
    tracking = parser.for_tracking()
    (task,) = tracking.tasks
    assert task.thresholds() == pytest.approx((0.4 * 0.55, 0.3, 0.3))  # the ball's candidates only
    assert parser.weak("ball_goal", Detection("ball", 0.3, 0, 0)) and not parser.weak("ball_goal", Detection("ball", 0.5, 0, 0))
    assert not parser.weak("ball_goal", Detection("robot", 0.31, 0, 0))


@pytest.mark.parametrize("with_ground", [True, False])
def test_frames_gain_track_ids_in_their_json(with_ground):
    track = FrameTracker()
    kps = np.array([[50, 40, 0.9], [50, 60, 0.9], [40, 60, 0.8], [60, 60, 0.8], [45, 90, 0.7], [55, 90, 0.7]], np.float32)
    lines = []
    for k in range(10):
        ball = Detection("ball", 0.9, 100 + 5 * k, 200, ground=(1.0 + 0.1 * k, 0.5) if with_ground else None)
        post = Detection("goalpost", 0.8, 300, 150)
        robot = RobotPose(kps + [3 * k, 0, 0], 0.8)
        frame = Frame(640, 480, {"ball_goal": Detections((ball, post)), "robot_pose": RobotPoses((robot,))}, stamp_ns=int(k * DT * 1e9))
        lines.append(track(frame).to_dict())
    assert [line["detections"][0]["track_id"] for line in lines] == [1] * 10
    assert all("track_id" not in line["detections"][1] for line in lines)  # goal posts are not tracked
    assert [line["robots"][0]["track_id"] for line in lines] == [1] * 10
    if with_ground:
        assert lines[-1]["detections"][0]["velocity"] == pytest.approx([3.0, 0.0], abs=0.5)  # 0.1 m per frame at 30 fps
    else:
        assert "velocity" not in lines[-1]["detections"][0]


def test_mot_metrics_count_perfect_tracks_and_an_identity_swap():
    from unified_net.tracking.metrics import mot_metrics

    def frames(swap_at=None):
        for k in range(20):
            truth = {"robot": [(0, (100.0 + k, 50.0)), (1, (300.0 - k, 50.0))]}
            ids = (7, 8) if swap_at is None or k < swap_at else (8, 7)
            yield truth, {"robot": [(ids[0], (101.0 + k, 50.0)), (ids[1], (299.0 - k, 50.0))], "ball": [(1, (10.0, 10.0))]}

    perfect = mot_metrics(frames())
    assert perfect["robot"]["MOTA"] == 1.0 and perfect["robot"]["IDF1"] == 1.0 and perfect["robot"]["id_switches"] == 0
    assert perfect["robot"]["MOTP_px"] == pytest.approx(1.0)
    assert perfect["ball"]["false_positives"] == 20 and perfect["ball"]["objects"] == 0
    swapped = mot_metrics(frames(swap_at=10))["robot"]
    assert swapped["id_switches"] == 2 and swapped["IDF1"] == pytest.approx(0.5) and swapped["MOTA"] == pytest.approx(0.95)


def test_matches_pool_into_one_score_with_their_identities_kept_apart():
    from unified_net.tracking.metrics import accumulate, summarise

    def frames(misses):  # one robot, truth id 0 and track id 7 in every match
        for k in range(20):
            yield {"robot": [(0, (100.0 + k, 50.0))]}, {"robot": [] if k < misses else [(7, (100.0 + k, 50.0))]}

    pooled = summarise([accumulate(frames(0)), accumulate(frames(10))])["robot"]
    assert pooled["objects"] == 40 and pooled["misses"] == 10 and pooled["id_switches"] == 0
    assert pooled["MOTA"] == pytest.approx(1 - 10 / 40)  # every object counts once, not a mean of the matches' MOTA
    assert summarise([accumulate(frames(10))])["robot"]["MOTA"] == pytest.approx(0.5)


def test_dont_care_truth_neither_hits_nor_misses():
    """A robot cut by the border (id None) costs nothing when missed, and a track on it is no
    false positive; a track beside it that belongs to a counted robot keeps its match."""
    from unified_net.tracking.metrics import mot_metrics, without_dont_care

    def frames(on_sliver: bool):
        for k in range(10):
            truth = {"robot": [(0, (100.0 + k, 50.0)), (None, (2.0, 60.0))]}
            hyp = [(7, (101.0 + k, 50.0))] + ([(9, (3.0, 60.0))] if on_sliver else [])
            yield truth, {"robot": hyp}

    for on_sliver in (False, True):
        m = mot_metrics(frames(on_sliver))["robot"]
        assert m["objects"] == 10 and m["misses"] == 0 and m["false_positives"] == 0 and m["MOTA"] == 1.0
    # Only one hypothesis goes to the don't-care object; a second one beside it is a false positive.
    kept, hyp = without_dont_care([(None, (2.0, 60.0))], [(9, (3.0, 60.0)), (8, (6.0, 60.0))], 20.0)
    assert kept == [] and hyp == [(8, (6.0, 60.0))]
    # The one-to-one assignment gives the counted robot its own hypothesis first when that is closer.
    kept, hyp = without_dont_care([(0, (10.0, 0.0)), (None, (25.0, 0.0))], [(7, (11.0, 0.0))], 20.0)
    assert kept == [(0, (10.0, 0.0))] and hyp == [(7, (11.0, 0.0))]


def test_synthetic_match_truth_carries_identities(tmp_path):
    from unified_net.synth.match import render_match
    from unified_net.tracking.metrics import read_truth

    path = tmp_path / "m.mcap"
    render_match(path, seconds=1.0, fps=4, seed=3, width=160, height=120, include_masks=False, progress=False)
    truth = read_truth(path)
    assert len(truth) == 4 and list(truth) == sorted(truth)
    balls = [objs.get("ball", []) for objs in truth.values()]
    assert all(i == 0 for frame in balls for i, _ in frame) and any(balls)
    robots = {i for objs in truth.values() for i, _ in objs.get("robot", [])}
    assert robots and robots - {None} <= set(range(10))
    # Each robot's truncation is recorded, and those cut beyond DONT_CARE_TRUNCATION are don't-care.
    from unified_net.tracking.metrics import DONT_CARE_TRUNCATION

    with open(path, "rb") as f:
        entries = [r for _, _, m in make_reader(f).iter_messages(topics=["/ground_truth"]) for r in json.loads(m.data)["robots"]]
    assert entries and all(0.0 <= r["truncated"] <= 1.0 for r in entries)
    ids = [i for objs in truth.values() for i, _ in objs.get("robot", [])]
    assert sum(i is None for i in ids) == sum(r["truncated"] > DONT_CARE_TRUNCATION for r in entries)


def test_infer_writes_track_ids_and_no_track_leaves_them_out(tmp_path, repo_root):
    """The stock command on the sample match: robots and balls keep ids over frames, ground
    tracks report velocities; --no-track gives the same lines without the tracking keys and
    without the weak balls (below the operating point) that continued a track."""
    import json

    from unified_net.cli.main import main
    from unified_net.model.checkpoint import default_model_path, read_checkpoint

    ball_threshold = read_checkpoint(default_model_path())["config"]["tasks"]["ball_goal"]["threshold"]["ball"]

    log = repo_root / "logs" / "sample_match.mcap"
    tracked, plain = tmp_path / "tracked.jsonl", tmp_path / "plain.jsonl"
    rrd = tmp_path / "tracked.rrd"
    assert main(["infer", str(log), "--jsonl", str(tracked), "--rrd", str(rrd), "--end", "1.0", "--threads", "1", "--no-progress"]) == 0
    assert main(["infer", str(log), "--jsonl", str(plain), "--end", "1.0", "--threads", "1", "--no-progress", "--no-track"]) == 0
    with_ids = [json.loads(line) for line in tracked.read_text().splitlines()]
    without = [json.loads(line) for line in plain.read_text().splitlines()]
    assert len(with_ids) == len(without) >= 5
    robot_ids = [r["track_id"] for line in with_ids for r in line["robots"]]
    assert robot_ids and len(set(robot_ids)) < len(robot_ids)  # some robot kept its id from one frame to the next
    weak = 0
    for a, b in zip(with_ids, without):
        for d in a["detections"]:
            assert ("track_id" in d) == (d["class"] in ("ball", "robot"))
            assert "velocity" not in d or "ground" in d  # velocities only where the ground position is known
            d.pop("track_id", None), d.pop("velocity", None)
        for r in a["robots"]:
            r.pop("track_id")
        continued = [d for d in a["detections"] if d["class"] == "ball" and d["score"] < ball_threshold]
        weak += len(continued)
        assert dict(a, detections=[d for d in a["detections"] if d not in continued]) == b
    assert weak <= len(with_ids)  # at most one weak ball a frame here (one ball on the field)

    # The recording draws the ground tracks as trails and the ball's speed and distance as series.
    from test_rerun_log import read_rrd

    temporal, _ = read_rrd(rrd)
    trails = [e for e in temporal if e.startswith("/field/") and e.endswith("/tracks")]
    assert trails and any(row.get("LineStrips3D:strips") for e in trails for row in temporal[e])
    ball_series = [e for e in temporal if e.startswith("/ball/")]
    assert any(e.endswith("/distance") for e in ball_series) and any(e.endswith("/speed") for e in ball_series)
    speeds = [row["Scalars:scalars"] for e in ball_series if e.endswith("/speed") for row in temporal[e]]
    assert all(0 <= v[0] < 20 for v in speeds)  # m/s: a ball, not a glitch


def test_eval_tracks_scores_a_synthetic_match_and_refuses_one_without_identities(tmp_path, repo_root, capsys):
    """The stock command on a short rendered match with the shipped model: per-class MOTA, IDF1
    and ID switches in the report and the JSON; the committed sample (rendered before the
    identities were recorded) is refused in one line before the network runs."""
    import json

    from unified_net.cli.main import main
    from unified_net.synth.match import render_match

    match = tmp_path / "m.mcap"
    render_match(match, seconds=2.0, fps=5, seed=5, width=320, height=240, include_masks=False, progress=False)
    out = tmp_path / "tracks.json"
    assert main(["eval", "--tracks", str(match), "--json", str(out), "--threads", "1", "--no-progress"]) == 0
    report = capsys.readouterr().out
    assert f"tracking on {match}:" in report and "MOTA" in report and "IDF1" in report
    result = json.loads(out.read_text())[str(match)]
    robots = result["robot"]
    assert robots["frames"] == 10 and robots["objects"] > 0
    assert robots["IDF1"] is not None and robots["IDF1"] > 0.3  # the shipped model finds and follows robots
    assert result["frames_without_results"] == 0
    assert main(["eval", "--tracks", str(repo_root / "logs" / "sample_match.mcap"), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "carries no identities" in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_bench_tracking_measures_a_simulated_topic_whose_tracks_hold():
    from unified_net.bench.tracking import simulated_frames, tracking_ms

    track = FrameTracker()
    ids = [[d.track_id for d in track(f).results["detections"].items] for f in simulated_frames(60, robots=4)]
    assert all(row == ids[0] for row in ids) and ids[0] == [1, 1, 2, 3, 4]  # the ball, then robots 1..4
    assert tracking_ms(frames=30) > 0


def test_each_kind_keeps_its_own_settings_and_one_max_age_overrides_them_all():
    from unified_net.tracking.frames import KIND_SETTINGS, tracker_settings

    tracker = Tracker(TrackerConfig(max_age=0.3), kinds={"ball": TrackerConfig(max_age=2.0)})
    first = [i for i, _ in tracker.update(0.0, [("ball", (100, 100), None), ("robot", (300, 100), None)])]
    later = [i for i, _ in tracker.update(1.0, [("ball", (102, 100), None), ("robot", (302, 100), None)])]  # both unseen for 1 s
    assert later[0] == first[0] and later[1] != first[1]  # the ball's track outlives the robot's
    config, kinds = tracker_settings()
    assert kinds == KIND_SETTINGS and kinds["ball"].max_age > config.max_age
    config, kinds = tracker_settings(0.7)
    assert config.max_age == 0.7 and {k: c.max_age for k, c in kinds.items()} == {k: 0.7 for k in KIND_SETTINGS}
    assert kinds["robot"].gate_m == KIND_SETTINGS["robot"].gate_m  # only the age is overridden
