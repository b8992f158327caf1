# @package _global_
# The paper's settings (LSGS-Loc, Sec. IV): top-3 retrieval with DB augmentation, 1D photometric
# search (gamma 0.2..2.0, Ns=30, alpha 0.8, beta 0.2), 200 Adam iterations with the Laplacian mask.
experiment_name: paper
