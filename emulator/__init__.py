"""The MBoard emulator: a pty board with servo, pymunk leg, terrain and sensor models.

It must not import `amos`: it implements the board side of the protocol itself.
"""

__version__ = "0.1.0"
