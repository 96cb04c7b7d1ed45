"""Which states each part of a state feedback may read: the block pattern of a decentralised ``K``.

The LMIs of :mod:`millsim.control.hinf` and :mod:`millsim.control.h2hinf` find ``K = W X^-1`` from a
Lyapunov variable ``X`` and ``W = K X``. With ``X`` block-diagonal over a partition of the states and ``W``
non-zero only where block ``i``'s inputs meet block ``i``'s states, ``X^-1`` is block-diagonal too, so ``K``
has exactly ``W``'s pattern: each controller reads only its own states, and the problem stays convex. The
price is conservatism: one block-diagonal ``X`` must certify the coupled closed loop.

A block with no inputs holds states no controller reads (the master stand's speed of a mill); a single
block of every state and every input is the ordinary, centralised feedback.
"""

from dataclasses import dataclass

import cvxpy as cp
import numpy as np

from millsim.errors import SynthesisError


@dataclass(frozen=True)
class BlockStructure:
    """A partition of the states into blocks and, for each block, the inputs its controller drives.

    Attributes
    ----------
    n_states, n_inputs : int
        Sizes of ``x`` and ``u``.
    state_blocks : tuple of tuple of int
        A partition of ``range(n_states)``: the states of each block.
    input_blocks : tuple of tuple of int
        For each block, the inputs driven from its states; disjoint, together ``range(n_inputs)``.

    Examples
    --------
    Two first-order plants, each with its own input, and a third state nobody reads:

    >>> s = BlockStructure(3, 2, ((0,), (1,), (2,)), ((0,), (1,), ()))
    >>> s.mask().astype(int).tolist()
    [[1, 0, 0], [0, 1, 0]]
    """

    n_states: int
    n_inputs: int
    state_blocks: tuple[tuple[int, ...], ...]
    input_blocks: tuple[tuple[int, ...], ...]

    def __post_init__(self):
        states = sorted(i for block in self.state_blocks for i in block)
        inputs = sorted(i for block in self.input_blocks for i in block)
        if len(self.state_blocks) != len(self.input_blocks):
            raise SynthesisError(
                f"structure: {len(self.state_blocks)} state blocks but {len(self.input_blocks)} input blocks"
            )
        if states != list(range(self.n_states)):
            raise SynthesisError(f"structure: the state blocks do not partition the {self.n_states} states")
        if inputs != list(range(self.n_inputs)):
            raise SynthesisError(f"structure: the input blocks do not partition the {self.n_inputs} inputs")

    @classmethod
    def full(cls, n_states: int, n_inputs: int) -> "BlockStructure":
        """One block: every input reads every state (the centralised feedback)."""
        return cls(n_states, n_inputs, (tuple(range(n_states)),), (tuple(range(n_inputs)),))

    @property
    def is_full(self) -> bool:
        return len(self.state_blocks) == 1

    def mask(self) -> np.ndarray:
        """Where ``K`` may be non-zero, shape (n_inputs, n_states)."""
        mask = np.zeros((self.n_inputs, self.n_states), dtype=bool)
        for states, inputs in zip(self.state_blocks, self.input_blocks):
            mask[np.ix_(inputs, states)] = True
        return mask

    def variables(self) -> tuple[cp.Expression, cp.Expression]:
        """``(X, W)``: a symmetric ``X`` block-diagonal over the state blocks, ``W`` zero outside the mask."""
        if self.is_full:
            return cp.Variable((self.n_states,) * 2, symmetric=True), cp.Variable((self.n_inputs, self.n_states))
        X_terms, W_terms = [], []
        for states, inputs in zip(self.state_blocks, self.input_blocks):
            P = np.eye(self.n_states)[:, states]  # embeds the block's states
            X_terms.append(P @ cp.Variable((len(states),) * 2, symmetric=True) @ P.T)
            if inputs:
                Q = np.eye(self.n_inputs)[:, inputs]
                W_terms.append(Q @ cp.Variable((len(inputs), len(states))) @ P.T)
        return sum(X_terms[1:], X_terms[0]), sum(W_terms[1:], W_terms[0])

    def gain(self, X: np.ndarray, W: np.ndarray) -> np.ndarray:
        """``K = W X^-1`` block by block, so that every entry outside the mask is exactly zero."""
        K = np.zeros((self.n_inputs, self.n_states))
        for states, inputs in zip(self.state_blocks, self.input_blocks):
            if inputs:
                block = X[np.ix_(states, states)]
                K[np.ix_(inputs, states)] = np.linalg.solve(block, W[np.ix_(inputs, states)].T).T  # X symmetric
        return K
