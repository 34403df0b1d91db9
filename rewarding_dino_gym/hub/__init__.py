"""Where heads come from and go to.

The low side, which the model code itself uses: the shipped heads' registry (:mod:`.registry`), the resolution of a
head's name, folder or Hub repo to a folder (:mod:`.resolve`, :mod:`.repo_ids`). The high side, which builds and
writes models: a task's head loaded once per process with its warnings (:mod:`.load`), and publishing a trained head
into a heads folder or onto the Hub (:mod:`.publish`, ``rdino heads publish/push``).
"""
