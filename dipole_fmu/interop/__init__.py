"""Running our FMUs and scenarios in third-party FMI tools (ecos, fmu-manipulation-toolbox
containers, a native C host), for the cross-checks in ``tests/`` and for users."""
