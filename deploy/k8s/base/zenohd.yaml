# The fleet's Zenoh routers, a mesh of two (any one may die): mutual TLS with the Certificate
# router (certificates.yaml, its names router, zenohd and each router's own) and access control
# by certificate name. Each router reads its own config, zenohd-<n>.json5 (made by `make docs`):
# the same access control, and a connection to every other router by its name under the
# headless Service zenohd-mesh, not to itself. A service dials the Service zenohd first (the
# router nearest to it), then each router by name (the kustomization's LING_ZENOH_CONNECT): when
# its router dies it joins another at once (bench/learner_scale.py: docs/deploy.md). More
# routers: raise replicas, and add their names to the Makefile's ROUTER_MESH (the files and the
# names come from it; tests/unit/test_deploy.py keeps the three together).
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: zenohd
spec:
  serviceName: zenohd-mesh
  replicas: 2
  podManagementPolicy: Parallel  # a router retries its peers until they are up
  selector:
    matchLabels:
      app.kubernetes.io/name: zenohd
  template:
    metadata:
      labels:
        app.kubernetes.io/name: zenohd
    spec:
      # The routers on different nodes where the cluster has them.
      topologySpreadConstraints:
        - maxSkew: 1
          topologyKey: kubernetes.io/hostname
          whenUnsatisfiable: ScheduleAnyway
          labelSelector:
            matchLabels:
              app.kubernetes.io/name: zenohd
      securityContext:
        runAsNonRoot: true
        runAsUser: 65534
        runAsGroup: 65534
        fsGroup: 65534
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: zenohd
          # Eclipse's router (a registry is reachable from a cluster). Where none is, ling/zenohd
          # (deploy/docker/Dockerfile, SERVICE=zenohd: the same router on eclipse-zenoh's wheel,
          # python -m ling.router, the same -c) takes its place through an overlay's images:.
          image: eclipse/zenoh:1.10.2
          args: ["-c", "/etc/zenoh/config/$(POD_NAME).json5"]
          env:
            - name: POD_NAME
              valueFrom:
                fieldRef:
                  fieldPath: metadata.name
          ports:
            - name: zenoh
              containerPort: 7447
          volumeMounts:
            - name: config
              mountPath: /etc/zenoh/config
              readOnly: true
            - name: tls
              mountPath: /etc/zenoh/pki
              readOnly: true
          # TCP only: the TLS handshake needs a client certificate; the services' probes, which
          # join the bus through the router, check the rest.
          readinessProbe:
            tcpSocket:
              port: zenoh
            periodSeconds: 5
          livenessProbe:
            tcpSocket:
              port: zenoh
            periodSeconds: 10
            failureThreshold: 6
          resources:
            requests:
              cpu: 100m
              memory: 64Mi
            limits:
              cpu: "1"
              memory: 256Mi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
      volumes:
        - name: config
          configMap:
            name: zenohd-config
        # The files where the configs expect them: /etc/zenoh/pki/{ca.crt,router.crt,router.key}.
        - name: tls
          secret:
            secretName: router-tls
            defaultMode: 0440
            items:
              - key: ca.crt
                path: ca.crt
              - key: tls.crt
                path: router.crt
              - key: tls.key
                path: router.key
---
apiVersion: v1
kind: Service
metadata:
  name: zenohd
spec:
  selector:
    app.kubernetes.io/name: zenohd
  ports:
    - name: zenoh
      port: 7447
      targetPort: zenoh
  # The nearest router: one in the client's own zone where there is one.
  trafficDistribution: PreferClose
---
# The routers by name (zenohd-0.zenohd-mesh): for each other, and for a service whose router
# died.
apiVersion: v1
kind: Service
metadata:
  name: zenohd-mesh
spec:
  clusterIP: None
  selector:
    app.kubernetes.io/name: zenohd
  ports:
    - name: zenoh
      port: 7447
      targetPort: zenoh
---
# A drain or an upgrade takes one router at a time.
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: zenohd
spec:
  maxUnavailable: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: zenohd
