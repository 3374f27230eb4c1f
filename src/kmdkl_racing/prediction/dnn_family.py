"""The DNN family: the MultiPath++-style baseline (`dnn.py`), which predicts all N steps at once.

Trained on the windows with a full future, against the OV's displacement c(k+n) - c(k) over
the network's horizon, with the Gaussian NLL of its N-step predictions as the loss and as the
validation NLL; its first step is the one-step delta y that the one-step metrics score. A
fine-tune (`start`) continues from the parent's network and keeps its normalisation.
"""
import numpy as np
import torch

from ..errors import InputError
from .dnn import DNNPredictor, MultiPathDNN, gaussian_nll_loss
from .features import NUM_TARGETS
from .fitting import Fit, fit, physical_metrics
from .kinds import ModelFamily, TrainedModel
from .loading import build_network, read_description
from .normalization import Normalization
from .settings import DNNArchitecture
from .storage import apply_state, load_model_files


class DNNFamily(ModelFamily):

    def data_horizon(self, settings, horizon: int) -> int:
        return max(horizon, settings.architecture.horizon)

    def train(self, kind, data, split, settings, track, horizon, rng, progress, start=None, start_windows=0) -> Fit:
        architecture = settings.architecture
        if architecture.horizon < horizon:
            raise InputError("the DNN's horizon (%d) is shorter than the prediction horizon %d"
                             % (architecture.horizon, horizon))
        usable = data.has_future
        train, validation, test = (part[usable[part]] for part in split)
        if len(train) < 2 or len(validation) == 0 or len(test) == 0:
            raise InputError("too few windows with a full %d-step future for the DNN" % horizon)
        if start is not None:
            architecture = start.network.architecture
        displacement = data.future_displacement(track)[:, :architecture.horizon]
        if start is None:
            normalization = Normalization.fit(data.z[train], displacement[train])
        else:  # a fine-tune keeps its parent's normalisation, the units its weights were fitted in
            normalization = start.normalization
        z = torch.as_tensor(normalization.windows(data.z), dtype=torch.float32)
        targets = torch.as_tensor(np.nan_to_num(normalization.targets(displacement)), dtype=torch.float32)
        model = MultiPathDNN(architecture) if start is None else start.network
        optimizer = torch.optim.Adam(model.parameters(), lr=settings.learning_rate, weight_decay=settings.weight_decay)

        def batch_loss(batch: np.ndarray) -> torch.Tensor:
            return gaussian_nll_loss(*model(z[batch]), targets[batch])

        def validation_nll() -> float:
            model.eval()
            with torch.no_grad():
                return float(gaussian_nll_loss(*model(z[validation]), targets[validation]))

        summary = fit(model, optimizer, train, settings, rng, batch_loss, validation_nll,
                      "%s %s" % ("train" if start is None else "fine-tune", kind.name), progress,
                      score_start=start is not None)
        with torch.no_grad():
            mean, log_variance = model(z[test])
        # the first step of the displacement is the one-step delta y
        one_step = physical_metrics(mean[:, 0].double().numpy(), np.exp(log_variance[:, 0].double().numpy()),
                                    data.y[test], normalization.y_mean[0], normalization.y_std[0])
        return Fit(model, normalization, summary, one_step)

    def load(self, kind, directory):
        metadata, state = load_model_files(directory, kind.name)
        model = build_network(directory, metadata, DNNArchitecture, MultiPathDNN)
        normalization, spec = read_description(directory, metadata, (model.horizon, NUM_TARGETS))
        apply_state(model, state, directory)
        return TrainedModel(model.eval(), normalization, spec), metadata

    def predictor(self, kind, track, model, options) -> DNNPredictor:
        return DNNPredictor(track, model.network, model.normalization, model.spec, options.samples, options.horizon,
                            options.dt, options.seed)


DNN_FAMILY = DNNFamily()
