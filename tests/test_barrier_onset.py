"""experiments.barrier_onset: where a car barrier turns positive for a head-on pedestrian."""
import numpy as np
import pytest

from experiments.barrier_onset import Args, head_on_pairs, main, onset


def test_the_onset_is_where_b_stays_positive_from_there_on():
    d = np.array([0.6, 0.8, 1.0, 1.3])
    assert onset(np.array([-1.0, 0.2, -0.1, 0.3]), d) == 1.3  # a positive blip is not the onset
    assert onset(np.array([-1.0, -0.5, 0.1, 0.3]), d) == 1.0
    assert onset(np.array([0.1, 0.1, 0.1, 0.1]), d) == 0.6
    assert onset(np.array([0.1, 0.1, 0.1, -0.1]), d) is None


def test_the_head_on_history_walks_toward_the_car_and_ends_at_each_distance():
    x, h = head_on_pairs(2.0, np.array([1.0, 2.5]), 1.0, history_len=8, dt=0.1)
    assert x[:, 3].tolist() == [2.0, 2.0] and float(x[:, :3].abs().sum()) == 0.0
    assert h[:, -1, 0].tolist() == pytest.approx([1.0, 2.5])
    assert h[0, 0, 0].item() == pytest.approx(1.7)  # 0.7 s ago at 1 m/s
    assert (h[..., 2] == -1.0).all() and (h[..., 1] == 0.0).all()


def test_the_shipped_car_barrier_turns_positive_farther_out_the_faster_the_car(tmp_path):
    result = main(Args(barriers="defaults=checkpoints/sncbf_car_p2.pt", labels="",
                       out=str(tmp_path / "run")))
    onsets = [result["defaults"][s]["onset"] for s in ("0", "1", "2")]
    assert None not in onsets and onsets[0] < onsets[2]
    assert onsets[0] >= 0.6  # car half-length plus pedestrian radius: 0.55 m
    assert (tmp_path / "run" / "table.md").is_file()


def test_bad_barrier_lists_and_grids_are_refused_with_the_setting_named():
    with pytest.raises(ValueError, match="--barriers"):
        Args(barriers="checkpoints/sncbf_car_p2.pt", labels="")
    with pytest.raises(ValueError, match="--labels"):
        Args(barriers="a=x.pt,b=y.pt", labels="one")
    with pytest.raises(ValueError, match="--distances"):
        Args(distances=(1.0, 0.8))
