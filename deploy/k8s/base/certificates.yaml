# The fleet's certificates, issued by cert-manager (https://cert-manager.io, v1.0 or later) from
# the fleet's CA: one Certificate per identity, its common name the identity (what gRPC's
# authentication and the router's access control read), its DNS names the identity and the
# Service it is reached by. Services and the router serve and connect (server and client auth);
# a robot only connects (client auth alone, no hosts), so its certificate cannot pose as a
# server. A service's names include localhost and 127.0.0.1: its exec probes dial 127.0.0.1.
# Each Secret holds ca.crt, tls.crt and tls.key; a workload mounts only its own.
#
# The Issuer signs with the CA in the Secret ling-ca, made by hand (deploy/README.md):
#   kubectl -n ling create secret tls ling-ca --cert=var/pki/ca.crt --key=var/pki/ca.key
apiVersion: cert-manager.io/v1
kind: Issuer
metadata:
  name: ling-ca
spec:
  ca:
    secretName: ling-ca
---
apiVersion: cert-manager.io/v1
kind: Certificate
metadata:
  name: translator
spec:
  secretName: translator-tls
  commonName: translator
  dnsNames: [translator, localhost]
  ipAddresses: ["127.0.0.1"]
  usages: [digital signature, server auth, client auth]
  privateKey:
    algorithm: ECDSA
    size: 256
    encoding: PKCS8
    rotationPolicy: Always
  issuerRef:
    name: ling-ca
    kind: Issuer
---
apiVersion: cert-manager.io/v1
kind: Certificate
metadata:
  name: knowledge
spec:
  secretName: knowledge-tls
  commonName: knowledge
  dnsNames: [knowledge, localhost]
  ipAddresses: ["127.0.0.1"]
  usages: [digital signature, server auth, client auth]
  privateKey:
    algorithm: ECDSA
    size: 256
    encoding: PKCS8
    rotationPolicy: Always
  issuerRef:
    name: ling-ca
    kind: Issuer
---
# learner: the Service, and the name one learner pod checks in another's certificate when it
# passes it a call at its pod IP (which no certificate holds).
apiVersion: cert-manager.io/v1
kind: Certificate
metadata:
  name: learner
spec:
  secretName: learner-tls
  commonName: learner
  dnsNames: [learner, "*.learner", localhost]
  ipAddresses: ["127.0.0.1"]
  usages: [digital signature, server auth, client auth]
  privateKey:
    algorithm: ECDSA
    size: 256
    encoding: PKCS8
    rotationPolicy: Always
  issuerRef:
    name: ling-ca
    kind: Issuer
---
# The routers' name, the Service the fleet dials (tls/zenohd:7447) and each router's own name
# under the headless Service (zenohd.yaml): every router of the mesh shows this certificate.
apiVersion: cert-manager.io/v1
kind: Certificate
metadata:
  name: router
spec:
  secretName: router-tls
  commonName: router
  dnsNames: [router, zenohd, zenohd-0.zenohd-mesh, zenohd-1.zenohd-mesh]
  usages: [digital signature, server auth, client auth]
  privateKey:
    algorithm: ECDSA
    size: 256
    encoding: PKCS8
    rotationPolicy: Always
  issuerRef:
    name: ling-ca
    kind: Issuer
---
apiVersion: cert-manager.io/v1
kind: Certificate
metadata:
  name: kuri-1
spec:
  secretName: kuri-1-tls
  commonName: robot-adapter/kuri-1
  dnsNames: [robot-adapter.kuri-1]
  usages: [digital signature, client auth]
  privateKey:
    algorithm: ECDSA
    size: 256
    encoding: PKCS8
    rotationPolicy: Always
  issuerRef:
    name: ling-ca
    kind: Issuer
---
apiVersion: cert-manager.io/v1
kind: Certificate
metadata:
  name: kuri-2
spec:
  secretName: kuri-2-tls
  commonName: robot-adapter/kuri-2
  dnsNames: [robot-adapter.kuri-2]
  usages: [digital signature, client auth]
  privateKey:
    algorithm: ECDSA
    size: 256
    encoding: PKCS8
    rotationPolicy: Always
  issuerRef:
    name: ling-ca
    kind: Issuer
