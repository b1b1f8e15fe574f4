# buf (https://buf.build): `make lint` runs `buf lint` and `buf breaking` on the contracts in proto/.
version: v2
modules:
  - path: proto
lint:
  use:
    - STANDARD
breaking:
  use:
    - FILE
