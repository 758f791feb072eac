"""Fixtures every test gets."""

import pytest

from easypoly import classes


@pytest.fixture(autouse=True)
def _own_class_vocabulary():
    """Each test starts from the built-in class vocabulary: a class one test registers (a
    config naming a new class does) is gone for the next."""
    yield
    if len(classes.CLASS_ID) > len(classes.BUILTIN_CLASSES):
        del classes._names[len(classes.BUILTIN_CLASSES) :]
        for name in [n for n, i in classes.CLASS_ID.items() if i >= len(classes.BUILTIN_CLASSES)]:
            del classes._ids[name]
