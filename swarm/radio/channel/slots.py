"""The compiled loop's codes and parameter slots, in a module of their own (no numba): the
engine fills the loop's parameter vectors by these names whichever form of the loop runs
(``compiled``: the built extension, or numba's JIT), and the loop reads them as constants.
"""

from __future__ import annotations

import numpy as np

DELIVERED, SNR, COLLISION, BURST, HALF_DUPLEX, QUEUE = 0, 1, 2, 3, 4, 5
RXEND, DETECT, TXEND, START, READY, ACCESS = 0, 1, 2, 3, 4, 5
INF = np.inf

# parameter slots of the float vector
P_WIN, P_PD_ON, P_PD_RSSI, P_PD_THR, P_PRE, P_SIG, P_HDR_RATE, P_RATE, P_NOISE, P_CCA, \
    P_SLOT, P_DIFS, P_EIFS, P_QDELAY, P_CAP_ON, P_CAP_MW, P_CAP_WIN, P_BOUND, P_HDR_BITS, \
    P_LORA_FLOOR = range(20)
# integer parameters
I_ACCESS, I_LORA, I_CONST, I_B, I_QFRAMES, I_CW = range(6)
