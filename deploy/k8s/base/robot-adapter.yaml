# One simulated Kuri per pod: the pod name (kuri-0, kuri-1, ...) is the robot id, through the
# downward API. Robots speak Zenoh only, so there is no Service; the StatefulSet gives the
# stable names. Health: the robot's liveliness token on the bus. Probes run `sh -c` because
# Kubernetes does not expand $(LING_ROBOT_ID) in exec probes when the value comes from a
# fieldRef.
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: kuri
spec:
  serviceName: kuri
  replicas: 2
  podManagementPolicy: Parallel
  selector:
    matchLabels:
      app.kubernetes.io/name: robot-adapter
  template:
    metadata:
      labels:
        app.kubernetes.io/name: robot-adapter
    spec:
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: robot-adapter
          image: ling/robot-adapter
          imagePullPolicy: IfNotPresent
          envFrom:
            - configMapRef:
                name: ling-bus
          env:
            - name: LING_ROBOT_ID
              valueFrom:
                fieldRef:
                  fieldPath: metadata.name
            - name: LING_ENVIRONMENT
              value: living_room
          volumeMounts:
            - name: var
              mountPath: /srv/ling/var
            - name: tmp
              mountPath: /tmp
          readinessProbe:
            exec:
              command:
                - sh
                - -c
                - exec python -m ling.healthcheck alive "robot-adapter/$LING_ROBOT_ID" --timeout 5
            periodSeconds: 15
            timeoutSeconds: 15
          livenessProbe:
            exec:
              command:
                - sh
                - -c
                - exec python -m ling.healthcheck alive "robot-adapter/$LING_ROBOT_ID" --timeout 5
            initialDelaySeconds: 30
            periodSeconds: 30
            timeoutSeconds: 15
            failureThreshold: 4
          resources:
            requests:
              cpu: 250m
              memory: 256Mi
            limits:
              cpu: "1"
              memory: 1Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
      volumes:
        - name: var
          emptyDir: {}
        - name: tmp
          emptyDir: {}
