"""The one exception of the adapters."""


class AdapterError(ValueError):
    """A message that cannot be converted; ``reason`` is a short word to count by.

    Reasons used: ``wrong_size``, ``bad_layout``, ``non_finite``, ``unknown_joint``.
    """

    def __init__(self, reason: str, detail: str):
        super().__init__(f'{reason}: {detail}')
        self.reason = reason
        self.detail = detail
