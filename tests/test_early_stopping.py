"""The learned models' training schedule (lfd.dynamics.learned.fit_with_early_stopping): best held-out
weights kept (per ensemble member where asked), training stopped after `patience` epochs without a gain of
`improvement` (a relative fall in the score)."""

import torch

from lfd.dynamics.learned import fit_with_early_stopping


class Scripted(torch.nn.Module):
    """A 'net' whose weights record the epoch that wrote them, one row per member."""

    def __init__(self, members: int = 1):
        super().__init__()
        self.w = torch.nn.Parameter(torch.zeros(members, 1))
        self.epoch = 0

    def run_epoch(self):
        self.epoch += 1
        with torch.no_grad():
            self.w.fill_(self.epoch)


def test_the_best_epochs_weights_are_kept_and_training_stops_after_patience_epochs_without_gain():
    net = Scripted()
    scores = iter([3.0, 2.0, 2.5, 2.0, 2.7, 1.0])  # best at epoch 2; epochs 3-5 do not beat it
    epochs, best = fit_with_early_stopping(net, 100, 3, net.run_epoch, lambda: next(scores))
    assert epochs == 5 and net.epoch == 5  # stopped before the 6th epoch's better score
    assert float(best) == 2.0 and net.w.detach().item() == 2.0  # epoch 2's weights restored


def test_each_member_keeps_its_own_best_and_any_members_gain_resets_patience():
    net = Scripted(members=2)
    scores = iter([[3.0, 3.0], [1.0, 4.0], [2.0, 2.0], [5.0, 5.0], [5.0, 5.0]])
    epochs, best = fit_with_early_stopping(net, 100, 2, net.run_epoch, lambda: torch.tensor(next(scores)),
                                           per_member=True)
    assert epochs == 5
    assert best.tolist() == [1.0, 2.0]
    assert net.w.flatten().tolist() == [2.0, 3.0]  # member 0 from epoch 2, member 1 from epoch 3


def test_without_held_out_rows_every_epoch_runs_and_the_last_weights_stay():
    net = Scripted()
    epochs, best = fit_with_early_stopping(net, 7, 1, net.run_epoch)
    assert (epochs, best, net.w.detach().item()) == (7, None, 7.0)


def test_gains_under_the_threshold_add_up_and_any_gain_keeps_the_weights():
    net = Scripted()
    # 0.6% an epoch: epoch 2 alone is no 1% gain on epoch 1, epoch 3 is (0.988 < 0.99); then nothing gains 1%
    # on 0.988 (0.982, 0.980) and patience 2 stops at epoch 5, keeping epoch 5's weights, its best score.
    scores = iter([1.0, 0.994, 0.988, 0.982, 0.980, 0.5])
    epochs, best = fit_with_early_stopping(net, 100, 2, net.run_epoch, lambda: next(scores), improvement=0.01)
    assert epochs == 5
    assert abs(float(best) - 0.980) < 1e-6 and net.w.detach().item() == 5.0


def test_without_a_threshold_any_fall_in_the_score_resets_patience():
    net = Scripted()
    scores = iter([1.0, 0.994, 0.988, 0.982, 0.980, 0.980, 0.980])
    epochs, best = fit_with_early_stopping(net, 100, 2, net.run_epoch, lambda: next(scores), improvement=0.0)
    assert epochs == 7 and abs(float(best) - 0.980) < 1e-6 and net.w.detach().item() == 5.0
