// One `swarm channel run` scene in ns-3 3.37 (Debian's libns3-dev): ad hoc 802.11a,
// broadcast frames through packet sockets, every setting of the ns3-80211a profile made
// explicit. Built and driven by bench/channel_ns3/compare.py; reads a plain-text scene:
//
//   fading 0|1          Nakagami m = 1 (Rayleigh) after the log-distance loss
//   seed N              ns-3's RngRun
//   duration S          stop time, s
//   node ID X Y         one per node, metres
//   frame INDEX NODE T BYTES   one per frame: ready at T s with BYTES of payload
//
// and prints, per frame, "tx INDEX START_S" when it goes on the air and
// "rx INDEX RECEIVER_ID TIME_S" for every node whose MAC receives it (at the end of
// the frame at that node).
#include "ns3/core-module.h"
#include "ns3/mobility-module.h"
#include "ns3/network-module.h"
#include "ns3/propagation-module.h"
#include "ns3/wifi-module.h"
#include "ns3/wifi-net-device.h"

#include <fstream>
#include <iomanip>
#include <iostream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

using namespace ns3;

struct Frame
{
    uint32_t index;
    uint32_t node;
    double t;
    uint32_t bytes;
};

static std::map<uint64_t, uint32_t> g_uidToFrame;
static std::map<uint32_t, uint32_t> g_nodeToId;

static void
TxBegin(WifiConstPsduMap psdus, WifiTxVector, double)
{
    for (auto& p : psdus)
    {
        uint64_t uid = p.second->GetPacket()->GetUid();
        auto it = g_uidToFrame.find(uid);
        if (it != g_uidToFrame.end())
        {
            std::cout << "tx " << it->second << " " << Simulator::Now().GetSeconds() << "\n";
        }
    }
}

// the MAC hands a frame up: record it (the MAC's trace, whatever socket would read it)
static void
Received(uint32_t receiver, Ptr<const Packet> p)
{
    auto it = g_uidToFrame.find(p->GetUid());
    if (it != g_uidToFrame.end())
    {
        std::cout << "rx " << it->second << " " << receiver << " "
                  << Simulator::Now().GetSeconds() << "\n";
    }
}

static void
SendFrame(Ptr<Socket> socket, PacketSocketAddress to, uint32_t index, uint32_t bytes)
{
    Ptr<Packet> p = Create<Packet>(bytes);
    g_uidToFrame[p->GetUid()] = index;
    socket->SendTo(p, 0, to);
}

int
main(int argc, char* argv[])
{
    std::string path;
    CommandLine cmd;
    cmd.AddValue("scene", "plain-text scene file", path);
    cmd.Parse(argc, argv);
    std::ifstream in(path);
    if (!in)
    {
        std::cerr << "cannot read " << path << "\n";
        return 2;
    }
    bool fading = false;
    uint32_t seed = 1;
    double duration = 1.0;
    std::vector<std::pair<uint32_t, Vector>> nodes;
    std::vector<Frame> frames;
    std::string line;
    while (std::getline(in, line))
    {
        std::istringstream ls(line);
        std::string key;
        ls >> key;
        if (key == "fading")
        {
            int f;
            ls >> f;
            fading = f != 0;
        }
        else if (key == "seed")
        {
            ls >> seed;
        }
        else if (key == "duration")
        {
            ls >> duration;
        }
        else if (key == "node")
        {
            uint32_t id;
            double x, y;
            ls >> id >> x >> y;
            nodes.push_back({id, Vector(x, y, 0.0)});
        }
        else if (key == "frame")
        {
            Frame f;
            ls >> f.index >> f.node >> f.t >> f.bytes;
            frames.push_back(f);
        }
    }
    std::cout << std::setprecision(12);
    RngSeedManager::SetSeed(1);
    RngSeedManager::SetRun(seed + 1);

    NodeContainer c;
    c.Create(nodes.size());
    std::map<uint32_t, uint32_t> idToNode;
    MobilityHelper mobility;
    Ptr<ListPositionAllocator> pos = CreateObject<ListPositionAllocator>();
    for (uint32_t i = 0; i < nodes.size(); ++i)
    {
        pos->Add(nodes[i].second);
        idToNode[nodes[i].first] = i;
        g_nodeToId[i] = nodes[i].first;
    }
    mobility.SetPositionAllocator(pos);
    mobility.SetMobilityModel("ns3::ConstantPositionMobilityModel");
    mobility.Install(c);

    YansWifiChannelHelper channel;
    channel.SetPropagationDelay("ns3::ConstantSpeedPropagationDelayModel");
    channel.AddPropagationLoss("ns3::LogDistancePropagationLossModel",
                               "Exponent", DoubleValue(3.0),
                               "ReferenceDistance", DoubleValue(1.0),
                               "ReferenceLoss", DoubleValue(46.6777));
    if (fading)
    {
        channel.AddPropagationLoss("ns3::NakagamiPropagationLossModel",
                                   "m0", DoubleValue(1.0), "m1", DoubleValue(1.0),
                                   "m2", DoubleValue(1.0));
    }
    YansWifiPhyHelper phy;
    phy.SetChannel(channel.Create());
    phy.Set("TxPowerStart", DoubleValue(16.0206));
    phy.Set("TxPowerEnd", DoubleValue(16.0206));
    phy.Set("RxNoiseFigure", DoubleValue(7.0));
    phy.Set("RxSensitivity", DoubleValue(-101.0));
    phy.Set("CcaSensitivity", DoubleValue(-82.0));
    phy.Set("CcaEdThreshold", DoubleValue(-62.0));
    phy.SetErrorRateModel("ns3::NistErrorRateModel");
    phy.SetPreambleDetectionModel("ns3::ThresholdPreambleDetectionModel",
                                  "Threshold", DoubleValue(4.0),
                                  "MinimumRssi", DoubleValue(-82.0));

    WifiHelper wifi;
    wifi.SetStandard(WIFI_STANDARD_80211a);
    wifi.SetRemoteStationManager("ns3::ConstantRateWifiManager",
                                 "DataMode", StringValue("OfdmRate6Mbps"),
                                 "ControlMode", StringValue("OfdmRate6Mbps"),
                                 "NonUnicastMode", StringValue("OfdmRate6Mbps"));
    WifiMacHelper mac;
    mac.SetType("ns3::AdhocWifiMac");
    NetDeviceContainer devs = wifi.Install(phy, mac, c);
    wifi.AssignStreams(devs, seed * 1000);

    PacketSocketHelper sockets;
    sockets.Install(c);
    std::vector<Ptr<Socket>> tx(nodes.size());
    std::vector<PacketSocketAddress> to(nodes.size());
    for (uint32_t i = 0; i < nodes.size(); ++i)
    {
        devs.Get(i)->GetObject<WifiNetDevice>()->GetMac()->TraceConnectWithoutContext(
            "MacRx", MakeBoundCallback(&Received, nodes[i].first));
        tx[i] = Socket::CreateSocket(c.Get(i), PacketSocketFactory::GetTypeId());
        tx[i]->Bind();
        PacketSocketAddress dst;
        dst.SetSingleDevice(devs.Get(i)->GetIfIndex());
        dst.SetPhysicalAddress(devs.Get(i)->GetBroadcast());
        dst.SetProtocol(0x88B5);
        to[i] = dst;
    }
    for (const auto& f : frames)
    {
        uint32_t n = idToNode[f.node];
        Simulator::Schedule(Seconds(f.t), &SendFrame, tx[n], to[n], f.index, f.bytes);
    }
    Config::ConnectWithoutContext("/NodeList/*/DeviceList/*/$ns3::WifiNetDevice/Phy/PhyTxPsduBegin",
                                  MakeCallback(&TxBegin));
    Simulator::Stop(Seconds(duration + 1.0));
    Simulator::Run();
    Simulator::Destroy();
    return 0;
}
