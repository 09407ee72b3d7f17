"""The learned models' training schedule (lfd.dynamics.learned.fit_with_early_stopping): best held-out
weights kept (per ensemble member where asked), training stopped after `patience` epochs without gain."""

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
