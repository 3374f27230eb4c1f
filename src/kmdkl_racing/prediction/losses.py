"""The kernel-metric losses of KM-DKL (paper Sec. IV-C, eqs. 2 and 3), exactly as written there.

`distance_matching_loss` pulls the latent kernel matrix of a mini-batch towards the kernel
matrix of its outputs, so that windows with similar one-step deltas get similar latent
policies; `sensitivity_loss` keeps the latent kernel less sensitive than the output kernel
(ln(l_y / l_phi)) and stops the latent cloud from spreading without bound.
"""
import torch


def distance_matching_loss(latent: torch.Tensor, targets: torch.Tensor, latent_kernel, output_kernel) -> torch.Tensor:
    """Eq. (2): (1/D) * sum over i != j of |k_phi(phi_i, phi_j) - k_y(y_i, y_j)|.

    latent: (D, L) encoder outputs of the mini-batch; targets: (D, 4) their outputs;
    latent_kernel, output_kernel: GPyTorch kernels with one (non-ARD) lengthscale each.
    """
    if latent.dim() != 2 or targets.dim() != 2 or latent.shape[0] != targets.shape[0]:
        raise ValueError("latent (D, L) and targets (D, n) must have the same D; got %s and %s"
                         % (tuple(latent.shape), tuple(targets.shape)))
    difference = (latent_kernel(latent, latent).to_dense() - output_kernel(targets, targets).to_dense()).abs()
    return (difference.sum() - difference.diagonal().sum()) / latent.shape[0]


def sensitivity_loss(output_lengthscale, latent_lengthscale, latent: torch.Tensor, w1: float,
                     alpha: float) -> torch.Tensor:
    """Eq. (3): ln(l_y / l_phi) + max(0, w1 * (sigma - alpha)).

    sigma is the (unbiased) standard deviation over all entries of the batch's (D, L) latent
    matrix; the lengthscales are those of k_y and k_phi (tensors, any shape of one element).
    """
    ratio = torch.log(torch.as_tensor(output_lengthscale).reshape(()) / torch.as_tensor(latent_lengthscale).reshape(()))
    spread = torch.std(latent)
    return ratio + torch.clamp(w1 * (spread - alpha), min=0.0)
